"""The small pieces everything else uses: the testbed's errors, a seeded random stream for
each purpose, planar geometry and linear algebra, colours, worker processes that end with
their parent, and network addresses. Nothing here knows of robots, worlds or filters."""
