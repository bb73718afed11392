"""Handing the object over: where to present it, and releasing it only on the person's pull."""
