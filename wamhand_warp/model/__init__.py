"""The robot and its scene: published parameters, the MJCF generator, the scene, pad contact, object mesh, tactile layout."""
