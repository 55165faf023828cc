# @package _global_
# Default profile: sized so that `fesrl run` finishes in minutes on 2 cores.
profile_name: quick
