"""pybullet world, shape library, hardware stand-ins and the SimPush dataset generator."""
