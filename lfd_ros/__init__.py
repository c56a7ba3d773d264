"""lfd_ros: Learning from Demonstration for torque-controlled arms."""
