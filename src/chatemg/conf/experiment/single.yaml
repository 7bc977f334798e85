# @package _global_
# One job: the cell the command line composes (e.g. chatemg-bench experiment=single method=self).
