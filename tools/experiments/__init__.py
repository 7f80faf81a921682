"""The seeds' experiments on the robot (real or simulated): identification, verification."""
