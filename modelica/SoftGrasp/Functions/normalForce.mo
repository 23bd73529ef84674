within SoftGrasp.Functions;
function normalForce "Normal contact force f_n = max(0, K*delta^n + C*delta_dot) for delta > 0, else 0 (eqs. 4-5)"
  input Real delta(unit = "m") "Penetration (positive when in contact)";
  input Real deltaDot(unit = "m/s") "Penetration rate";
  input Real K "Contact stiffness, N/m^n (eq. 6)";
  input Real C(unit = "N.s/m") "Contact damping (eq. 8)";
  input Real n(unit = "1") "Exponent of the force-penetration law";
  output Real fn(unit = "N") "Normal force, never pulling";
algorithm
  // Written with max/sign instead of an if-expression: rumoca 0.9.20 constant-folds if-expressions
  // inside functions. max(0, sign(delta)) is 1 in contact and 0 otherwise; relations inside a
  // function never generate events, and the law is continuous in delta.
  fn := max(0, sign(delta))*max(0, K*max(delta, 0)^n + C*deltaDot);
end normalForce;
