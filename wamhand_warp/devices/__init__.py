"""The robot's devices as stages of the loop: joint servos, the TorqueSwitch law, and the sensors (encoders, F/T, tactile)."""
