"""The paper's control blocks (grasp, planner, hand model, impedance, CLIK) and the controller that wires them."""
