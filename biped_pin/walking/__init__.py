"""Walking layer: virtual constraint h_d, controllers, gait parameters and the hybrid simulation."""
