# Trivial generator (issue 28; docs/method.md section 8): each channel's last prompt value,
# held for every generated step. Learns nothing and never reads past the prompt.
_target_: chatemg.generators.trivial.Persistence
display:
  label: Persistence
  order: 80
  colour: navy  # a trivial generator: one fixed colour, the bar to clear
