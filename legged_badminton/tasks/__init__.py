"""Task configs: one small module per task, each calling ``register(...)`` at import. The registry imports every
module of this package on first use (and the ``legged_badminton.tasks`` entry points of installed packages), so a
new task is a new file here and edits no library file."""
