"""Reading a written .rrd back with rerun's own reader (rerun.chunk.RrdReader), for the playback tests."""

from __future__ import annotations

from collections import defaultdict

from rerun.chunk import RrdReader


class Recording:
    """Entity -> component columns, temporal row counts, and the chunks, of a recording's first store."""

    def __init__(self, path):
        reader = RrdReader(str(path))
        self.blueprints = reader.blueprints()
        self.components: dict[str, set[str]] = defaultdict(set)
        self.temporal_rows: dict[str, int] = defaultdict(int)
        self.static: set[str] = set()
        self.batches: dict[str, list] = defaultdict(list)
        for chunk in reader.store().stream().to_chunks():
            batch = chunk.to_record_batch()
            path = chunk.entity_path
            self.components[path].update(n for n in batch.schema.names if ":" in n)
            self.batches[path].append(batch)
            if chunk.is_static:
                self.static.add(path)
            else:
                self.temporal_rows[path] += chunk.num_rows

    @property
    def entities(self) -> set[str]:
        return set(self.components)

    def values(self, path: str, column: str) -> list:
        """Every logged value of one component column of an entity (static first, then in chunk order)."""
        out = []
        for batch in self.batches[path]:
            if column in batch.schema.names:
                out += [v for v in batch.column(column).to_pylist() if v is not None]
        return out

    def has(self, path: str, archetype: str) -> bool:
        return any(c.startswith(archetype + ":") for c in self.components.get(path, ()))
