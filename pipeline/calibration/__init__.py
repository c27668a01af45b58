"""Calibrating a helmet with its own software: the camera, the camera-IMU rotation and offset."""
