"""The control law: virtual frame, potentials, internal forces, the IPC / IPC-IF tick (its
numpy specification and its compiled kernel), its configuration and the safety limits."""
