"""Colours of the debug visuals (RGB / RGBA, 0-255), one place so that the recording reads the same for every task:
truth is green, what the robot perceives or is told is orange, the filter is blue."""

TRUE = (60, 200, 90)  # ground truth: the shuttle, its trail, the true interception
TRUE_FAINT = (60, 200, 90, 120)
TOLD = (250, 150, 30)  # what the policy is told: the perceived interception, velocity and face normal at T
DETECTION = (250, 220, 40)  # measurements delivered to the filter (at their shutter position)
ESTIMATE = (60, 140, 250)  # EKF state and its predicted path
CAMERA = (200, 200, 255)
RACKET = (230, 60, 200)  # the sweet spot and the racket-face normal now
COURT_LINES = (245, 245, 245)
COURT_FLOOR = (40, 105, 70, 255)
NET = (30, 30, 30)
LIMIT = (230, 40, 40)
