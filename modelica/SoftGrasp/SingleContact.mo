within SoftGrasp;
model SingleContact "Rigid hemispherical fingertip indenting and sliding on a deformable foam body (eqs. 4-10)"
  // Materials: fingertip (1) and object (2).
  parameter Real E1(unit = "Pa", min = 0) = 210e9 "Young's modulus of the fingertip (steel-like)";
  parameter Real nu1(unit = "1", min = -1, max = 0.5) = 0.3 "Poisson's ratio of the fingertip";
  parameter Real E2(unit = "Pa", min = 0) = 4.928e6 "Young's modulus of the object (the paper's foam)";
  parameter Real nu2(unit = "1", min = -1, max = 0.5) = 0.39 "Poisson's ratio of the object";
  parameter Real R(unit = "m", min = 0) = 0.01 "Fingertip hemisphere radius";
  parameter Real n(unit = "1", min = 1) = 1.5 "Exponent of the normal law (1.5: Hertz)";
  parameter Real gamma(unit = "N.s/m2", min = 0) = 10 "Damping constant of eq. 8";
  parameter Real mu(unit = "1", min = 0) = 0.5 "Coulomb friction coefficient";
  parameter Real kt(unit = "N/m", min = 0) = 1e4 "Tangential stick stiffness (eq. 10)";
  parameter Real ct(unit = "N.s/m", min = 0) = 1 "Tangential stick damping (eq. 10)";
  parameter Real fCrit(unit = "Hz", min = 0) = 200 "Cut-off of the critically damped filter that turns the prescribed motion into a smooth position and velocity";
  parameter Real tauRelax(unit = "s", min = 0) = 1e-4 "Time constant with which a slipping anchor is pulled back onto the slip limit";
  parameter Real vSlip(unit = "m/s", min = 0) = 1e-6 "Sliding speed above which a contact at the friction limit counts as slipping";
  parameter Real tauReset(unit = "s", min = 0) = 1e-3 "Time constant with which the anchor resets onto the contact point out of contact";
  // Psi, K and C depend on parameters only, but rumoca 0.9.20 cannot write a parameter bound to a
  // function call into modelDescription.xml, so they are (constant) variables here.
  Real Psi(unit = "Pa") = Functions.effectiveModulus(E1, nu1, E2, nu2) "Effective modulus (eq. 7)";
  Real K = Functions.contactStiffness(Psi, R) "Contact stiffness (eq. 6), N/m^n";
  Real C(unit = "N.s/m") = Functions.contactDamping(R, gamma) "Contact damping (eq. 8)";
  input Real deltaRef(unit = "m", start = 0) "Prescribed normal indentation of the tip into the undeformed surface";
  input Real uRef(unit = "m", start = 0) "Prescribed tangential displacement of the tip";
  // States; the outputs below copy them (rumoca 0.9.20 gives states the causality "local").
  Real pen(unit = "m", start = 0, fixed = true) "Penetration (state)";
  Real penRate(unit = "m/s", start = 0, fixed = true) "Penetration rate (state)";
  Real slide(unit = "m", start = 0, fixed = true) "Tangential position (state)";
  Real slideRate(unit = "m/s", start = 0, fixed = true) "Tangential velocity (state)";
  Real anchor(unit = "m", start = 0, fixed = true) "Sticking anchor (state)";
  output Real delta(unit = "m") "Penetration";
  output Real deltaDot(unit = "m/s") "Penetration rate";
  output Real u(unit = "m") "Tangential position of the tip";
  output Real uDot(unit = "m/s") "Tangential velocity of the tip (sliding velocity V_t)";
  output Real s(unit = "m") "Sticking anchor P_s";
  output Real w(unit = "m") "Tangential deformation P_c - P_s";
  output Real fn(unit = "N") "Normal force on the tip, pushing it out of the body";
  output Real ft(unit = "N") "Tangential force on the tip";
  output Real slipping(unit = "1") "1 while sliding at the friction limit, 0 while sticking or out of contact";
protected
  Real omega(unit = "rad/s") = 2*3.14159265358979323846*fCrit;
  Real wLimit(unit = "m") "Largest stick deformation, mu*fn/kt";
  Real anchorRate(unit = "m/s") "Velocity of the anchor";
  Real wDot(unit = "m/s") "Rate of the tangential deformation";
equation
  // Prescribed motion through a critically damped second-order filter (as MSL's Position source
  // with exact = false): the contact law sees a smooth penetration and its rate.
  der(pen) = penRate;
  der(penRate) = omega^2*(deltaRef - pen) - 2*omega*penRate;
  der(slide) = slideRate;
  der(slideRate) = omega^2*(uRef - slide) - 2*omega*slideRate;
  delta = pen;
  deltaDot = penRate;
  u = slide;
  uDot = slideRate;
  s = anchor;
  fn = Functions.normalForce(delta, deltaDot, K, C, n);
  w = u - s;
  wLimit = mu*fn/kt;
  // Anchor: fixed while sticking; follows the contact point while slipping (|w| at the slip limit and
  // moving outward), relaxed back onto the limit when fn drops; reset onto the point out of contact.
  der(anchor) = anchorRate;
  // (the slip test has a relative tolerance of 1e-4 so that |w| resting on the limit reads as slip)
  anchorRate = noEvent(if delta <= 0 then w/tauReset else if abs(w) >= wLimit*(1 - 1e-4) then (if w*uDot > 0 then uDot else 0) + (w - wLimit*w/max(abs(w), 1e-15))/tauRelax else 0);
  // Function arguments are plain variables: rumoca 0.9.20 crashes on expression arguments to
  // functions using min/max, and mishandles der() used outside its own equation.
  wDot = uDot - anchorRate;
  ft = Functions.saturatedTangentialForce(w, wDot, fn, mu, kt, ct);
  slipping = noEvent(if delta > 0 and abs(w) >= wLimit*(1 - 1e-4) and abs(uDot) > vSlip then 1 else 0);
  annotation(experiment(StartTime = 0, StopTime = 1, Interval = 0.001));
end SingleContact;
