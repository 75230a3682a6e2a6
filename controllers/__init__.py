"""Controllers: IK, grasp policy and robot backends (sim, ur_rtde)."""
