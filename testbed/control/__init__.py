"""Control: the route follower that turns a route and a pose estimate into wheel speeds
(:mod:`~testbed.control.follower`)."""
