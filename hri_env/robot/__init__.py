"""The robot, shared by simulation and hardware: pinocchio model, task path, speed executor."""
