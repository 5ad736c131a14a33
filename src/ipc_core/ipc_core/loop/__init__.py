"""The closed loop: scenarios, the per-tick loop objects and the in-process runner."""
