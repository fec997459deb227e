"""The badminton court in the task's court frame (BWF dimensions).

Court frame (the trajectory pool's and the deployment pipeline's map frame): origin at the centre of the robot's
half court on the floor, x toward the net and the opponent, y to the left, z up. Each env's court frame is its env
origin with the world axes (the robot starts near the origin facing +x).
"""

from __future__ import annotations

HALF_LENGTH = 6.70  # m, net to back boundary (court 13.40 m long)
NET_X = HALF_LENGTH / 2  # the net, 3.35 m ahead of the origin
NET_HEIGHT = 1.55  # m at the posts (1.524 m at the centre)
SINGLES_HALF_WIDTH = 5.18 / 2
DOUBLES_HALF_WIDTH = 6.10 / 2
SHORT_SERVICE_X = NET_X - 1.98  # short service line, 1.98 m from the net
BACK_X = -NET_X  # back boundary of the robot's half
DOUBLES_LONG_SERVICE_X = BACK_X + 0.76
OPPONENT_BACK_X = NET_X + HALF_LENGTH

# the robot's singles service area (both service courts, back boundary to short service line): fig. S1's region
SERVICE_AREA = (BACK_X, SHORT_SERVICE_X, -SINGLES_HALF_WIDTH, SINGLES_HALF_WIDTH)


def in_service_area(points):
    """Per point (court frame, (..., >= 2): x, y first), whether it lies over the robot's service area, borders
    included; numpy arrays or torch tensors."""
    x0, x1, y0, y1 = SERVICE_AREA
    x, y = points[..., 0], points[..., 1]
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


def court_lines() -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Floor line segments ((x0, y0), (x1, y1)) of the whole court (both halves, doubles and singles), for drawing."""
    xs = (BACK_X, OPPONENT_BACK_X)
    lines = []
    for y in (-DOUBLES_HALF_WIDTH, -SINGLES_HALF_WIDTH, SINGLES_HALF_WIDTH, DOUBLES_HALF_WIDTH):
        lines.append(((xs[0], y), (xs[1], y)))  # side lines
    for x in (BACK_X, DOUBLES_LONG_SERVICE_X, SHORT_SERVICE_X, NET_X + 1.98, OPPONENT_BACK_X - 0.76, OPPONENT_BACK_X):
        lines.append(((x, -DOUBLES_HALF_WIDTH), (x, DOUBLES_HALF_WIDTH)))  # base and service lines
    lines.append(((BACK_X, 0.0), (SHORT_SERVICE_X, 0.0)))  # centre lines
    lines.append(((NET_X + 1.98, 0.0), (OPPONENT_BACK_X, 0.0)))
    return lines


def court_origin(env):
    """(N, 3) the court frame's origin of every env in the world: the env origin on the floor plane z = 0 (the
    terrain's bumps rise 0-6 cm above it; shuttle heights are world heights)."""
    import torch

    o = env.env_origins
    return torch.cat([o[:, :2], torch.zeros_like(o[:, 2:])], dim=-1)
