"""The simulated world: MuJoCo hand + object, contacts, surface normals, wrench profiles."""
