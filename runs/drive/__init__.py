"""Many runs at once: compare, sweep and reproduce, which plan runs, build their command lines and
reuse or resume them."""
