"""Model layer: URDF/MJCF export, the Pinocchio model wrapper, walker descriptions (loop closures, feet, (q_i, q_m))."""
