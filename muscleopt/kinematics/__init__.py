"""Forward kinematics of the skeleton over arrays of poses."""
