"""The robot's world: rooms and their grids (`room`), wall geometry (`geometry`), the
robot's sensors, turns and noise (`robot`, `world_settings`), the wall index that keeps
a step cheap in large rooms (`spatial`), and which cells a behaviour targets
(`behaviours`). The rules are docs/robot-world.md's; nothing here runs a program."""
