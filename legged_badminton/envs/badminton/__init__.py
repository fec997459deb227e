"""The badminton task: swing and shuttle commands, observation and reward terms, the task config builder."""
