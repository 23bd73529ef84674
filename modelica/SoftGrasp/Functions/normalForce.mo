within SoftGrasp.Functions;
function normalForce "Normal contact force f_n = max(0, K*delta^n + C*delta_dot) for delta > 0, else 0 (eqs. 4-5)"
  input Real delta(unit = "m") "Penetration (positive when in contact)";
  input Real deltaDot(unit = "m/s") "Penetration rate";
  input Real K "Contact stiffness, N/m^n (eq. 6)";
  input Real C(unit = "N.s/m") "Contact damping (eq. 8)";
  input Real n(unit = "1") "Exponent of the force-penetration law";
  output Real fn(unit = "N") "Normal force, never pulling";
algorithm
  // noEvent: the law is continuous in delta, so no event iteration is needed (and rumoca 0.9.20
  // would otherwise generate an event for every contact at every crossing).
  fn := noEvent(if delta > 0 then max(0, K*delta^n + C*deltaDot) else 0);
end normalForce;
