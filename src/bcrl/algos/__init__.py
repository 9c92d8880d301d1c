"""Algorithms: pure update functions of (state, trajectory, episode, key) that train on the
episode's steps in the order and granularity given by `bcrl.order`."""
