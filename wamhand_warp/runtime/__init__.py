"""The run loop, graph capture of the stages, and the bare scene."""
