"""Algorithm 2 of the report: learn a policy by alternating model fits, policy searches and
interaction with the (simulated) system. See :mod:`pilco_cli.learn.loop`."""
