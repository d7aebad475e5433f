"""The peg domain: peg-in-hole on a Franka Panda in PyBullet (domain.py is what the stages ask of it)."""
