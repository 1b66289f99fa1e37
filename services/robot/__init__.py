"""Robot bridge service: a real (or emulated) TurtleBot 4 behind the robot port, onto the SPLC bus."""
