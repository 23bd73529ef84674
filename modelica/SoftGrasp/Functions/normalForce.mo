within SoftGrasp.Functions;
function normalForce "Normal contact force f_n = max(0, K*delta^n + C*delta_dot) for delta > 0, else 0 (eqs. 4-5)"
  input Real delta(unit = "m") "Penetration (positive when in contact)";
  input Real deltaDot(unit = "m/s") "Penetration rate";
  input Real K "Contact stiffness, N/m^n (eq. 6)";
  input Real C(unit = "N.s/m") "Contact damping (eq. 8)";
  input Real n(unit = "1") "Exponent of the force-penetration law";
  output Real fn(unit = "N") "Normal force, never pulling";
algorithm
  // No if-expression and no sign(): rumoca 0.9.20 constant-folds if-expressions inside functions
  // and writes sign() into C as an undefined function. The contact indicator is a ramp over
  // 1e-12 m of penetration, i.e. exactly 1 for any physical contact and 0 without one (so that
  // damping alone never pulls or pushes out of contact).
  fn := min(1, max(0, delta/1e-12))*max(0, K*max(delta, 0)^n + C*deltaDot);
end normalForce;
