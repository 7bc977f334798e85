# Train on the support set alone.
name: self
class: chatemg.bench.methods.SelfMethod
display:
  label: Self
  order: 10
  colour: C0
