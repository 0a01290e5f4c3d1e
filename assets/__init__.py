"""MJCF models of the WAM 7-DOF, the wrist F/T sensor and the BarrettHand BH8-280 (package data)."""
