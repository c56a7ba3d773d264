"""sim_bridge: MuJoCo Franka Panda + Bota-like F/T sensor standing in for the real arm."""
