"""Mechanism layer: the leg linkage, its synthesis against a target gait, and the biped composition."""
