"""Tasks run on the loop: the paper's case study."""
