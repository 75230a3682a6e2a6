"""Loopback UR controller emulator (``evgrasp ursim``) for the unmodified ur_rtde client."""
