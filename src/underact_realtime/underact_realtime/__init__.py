"""The realtime control process: hardware read -> both controllers -> supervisor -> write, in one loop."""
