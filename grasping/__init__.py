"""Grasping: the bounding-box heuristic planner (object frame, three strategies, Algorithm 1). Pure geometry."""
