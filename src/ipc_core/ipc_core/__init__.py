"""ipc_core: object-level impedance control of a multi-finger hand (numpy + MuJoCo only)."""
