"""Models of the unit under test: the fixture's motion, the sensor's errors, the MPU6050 chip and
the calibration record the firmware keeps in EEPROM."""
