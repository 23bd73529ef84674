within SoftGrasp;
model SingleContact "Rigid hemispherical fingertip indenting and sliding on a deformable foam body (eqs. 4-10)"
  // Materials: fingertip (1) and object (2).
  parameter SoftGrasp.Units.ModulusOfElasticity E1(min = 0) = 210e9 "Young's modulus of the fingertip (steel-like)";
  parameter SoftGrasp.Units.PoissonNumber nu1(min = -1, max = 0.5) = 0.3 "Poisson's ratio of the fingertip";
  parameter SoftGrasp.Units.ModulusOfElasticity E2(min = 0) = 4.928e6 "Young's modulus of the object (the paper's foam)";
  parameter SoftGrasp.Units.PoissonNumber nu2(min = -1, max = 0.5) = 0.39 "Poisson's ratio of the object";
  parameter SoftGrasp.Units.Length R(min = 0) = 0.01 "Fingertip hemisphere radius";
  parameter Real n(unit = "1", min = 1) = 1.5 "Exponent of the normal law (1.5: Hertz)";
  parameter SoftGrasp.Units.DampingConstant gamma(min = 0) = 10 "Damping constant of eq. 8";
  parameter SoftGrasp.Units.CoefficientOfFriction mu(min = 0) = 0.5 "Coulomb friction coefficient";
  parameter SoftGrasp.Units.TranslationalSpringConstant kt(min = 0) = 1e4 "Tangential stick stiffness (eq. 10)";
  parameter SoftGrasp.Units.TranslationalDampingConstant ct(min = 0) = 1 "Tangential stick damping (eq. 10)";
  parameter SoftGrasp.Units.Frequency fCrit(min = 0) = 200 "Cut-off of the critically damped filter that turns the prescribed motion into a smooth position and velocity";
  parameter SoftGrasp.Units.Time tauRelax(min = 0) = 1e-4 "Time constant with which a slipping contact returns onto the slip limit";
  parameter SoftGrasp.Units.Velocity vSlip(min = 0) = 1e-6 "Sliding speed above which a contact at the friction limit counts as slipping";
  parameter SoftGrasp.Units.Time tauReset(min = 0) = 1e-3 "Time constant with which the tangential deformation resets out of contact";
  // Psi, K and C depend on parameters only, but rumoca 0.9.20 cannot write a parameter bound to a
  // function call into modelDescription.xml, so they are (constant) variables here.
  SoftGrasp.Units.Pressure Psi = Functions.effectiveModulus(E1, nu1, E2, nu2) "Effective modulus (eq. 7)";
  Real K = Functions.contactStiffness(Psi, R) "Contact stiffness (eq. 6), N/m^n";
  SoftGrasp.Units.TranslationalDampingConstant C = Functions.contactDamping(R, gamma) "Contact damping (eq. 8)";
  input SoftGrasp.Units.Length deltaRef(start = 0) "Prescribed normal indentation of the tip into the undeformed surface";
  input SoftGrasp.Units.Length uRef(start = 0) "Prescribed tangential displacement of the tip";
  // States; the outputs below copy them (rumoca 0.9.20 gives states the causality "local").
  SoftGrasp.Units.Length pen(start = 0, fixed = true) "Penetration (state)";
  SoftGrasp.Units.Velocity penRate(start = 0, fixed = true) "Penetration rate (state)";
  SoftGrasp.Units.Length slide(start = 0, fixed = true) "Tangential position (state)";
  SoftGrasp.Units.Velocity slideRate(start = 0, fixed = true) "Tangential velocity (state)";
  SoftGrasp.Units.Length wDef(start = 0, fixed = true) "Tangential deformation P_c - P_s (state)";
  output SoftGrasp.Units.Length delta "Penetration";
  output SoftGrasp.Units.Velocity deltaDot "Penetration rate";
  output SoftGrasp.Units.Length u "Tangential position of the tip";
  output SoftGrasp.Units.Velocity uDot "Tangential velocity of the tip (sliding velocity V_t)";
  output SoftGrasp.Units.Length s "Sticking anchor P_s";
  output SoftGrasp.Units.Length w "Tangential deformation P_c - P_s";
  output SoftGrasp.Units.Force fn "Normal force on the tip, pushing it out of the body";
  output SoftGrasp.Units.Force ft "Tangential force on the tip";
  output Real slipping(unit = "1") "1 while sliding at the friction limit, 0 while sticking or out of contact";
protected
  SoftGrasp.Units.AngularFrequency omega = 2*3.14159265358979323846*fCrit;
  SoftGrasp.Units.Length wn "Magnitude of the tangential deformation, |w|";
  SoftGrasp.Units.Velocity slipRate "Slip velocity: the part of the sliding that would stretch w beyond mu*fn/kt, plus the return onto the limit";
  SoftGrasp.Units.Velocity wDot "Rate of the tangential deformation";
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
  fn = Functions.normalForce(delta, deltaDot, K, C, n);
  // Stick/slip in rate form, the generated grasp bodies' law (orchestrator/model/modelgen.py) on one
  // tangent axis: the deformation w follows the sliding while sticking; at the limit
  // k_t*|w| >= mu*f_n (relative tolerance 1e-4, so that |w| resting on the limit reads as slip) the
  // slip rate removes the outward part of the sliding and returns w onto the limit with the time
  // constant tauRelax when f_n drops; out of contact w resets with tauReset.
  w = wDef;
  s = u - w;
  // (abs in noEvent: rumoca 0.9.20 counts a bare abs as a relation, and a model with relations gets
  // no Co-Simulation interface)
  wn = noEvent(abs(w));
  slipRate = noEvent(if kt*wn >= mu*fn*(1 - 1e-4) and wn > 0 then max(0, w*uDot/wn) + max(0, kt*wn - mu*fn)/(kt*tauRelax) else 0);
  wDot = noEvent(if fn > 0 then uDot - slipRate*w/max(wn, 1e-15) else -w/tauReset);
  der(wDef) = wDot;
  // Function arguments are plain variables: rumoca 0.9.20 crashes on expression arguments to
  // functions using min/max.
  ft = Functions.saturatedTangentialForce(w, wDot, fn, mu, kt, ct);
  slipping = noEvent(if fn > 0 and kt*wn >= mu*fn*(1 - 1e-4) and abs(uDot) > vSlip then 1 else 0);
  annotation(experiment(StartTime = 0, StopTime = 1, Interval = 0.001), Documentation(info = "<html>
<p>A rigid hemispherical fingertip of radius R (material 1) indents a deformable body (material 2)
by the prescribed depth <code>deltaRef</code> and slides tangentially by <code>uRef</code>; both
pass a critically damped second-order filter of cut-off <code>fCrit</code> (as
<code>Modelica.Mechanics.Translational.Sources.Position</code> with <code>exact = false</code>), so
the contact law sees a smooth penetration &delta; and rate.</p>
<p>Normal force (Zaidi et al. 2020, eqs. 4-8): f<sub>n</sub> = max(0, K &delta;<sup>n</sup> + C d&delta;/dt)
in contact, K = 2 &Psi; &radic;R, C = 4 &pi; R &gamma;, &Psi; = 1/((1 - &nu;<sub>1</sub><sup>2</sup>)/E<sub>1</sub>
+ (1 - &nu;<sub>2</sub><sup>2</sup>)/E<sub>2</sub>).</p>
<p>Friction (eqs. 9-10), in rate form: the tangential deformation w = P<sub>c</sub> - P<sub>s</sub>
between the contact point and the sticking anchor is a state. While |w| &lt; &mu; f<sub>n</sub>/k<sub>t</sub>
it follows the sliding (the anchor stays) and the force is the stick spring-damper
-(k<sub>t</sub> w + c<sub>t</sub> dw/dt); at the limit the slip rate removes the part of the sliding
that would stretch w further (the anchor follows the contact point: slip at &mu; f<sub>n</sub>) and
returns w onto the limit with the time constant <code>tauRelax</code> when f<sub>n</sub> drops; out
of contact w resets with <code>tauReset</code>. This is the stick/slip law of the generated grasp
bodies (one per fingertip, there on the tangent plane of the contact normal) on one tangent axis.
<code>slipping</code> is 1 while the contact slides at the friction limit.</p>
<p>See <code>Examples.PressAndSlide</code> for a press of 0.5 mm into the paper's foam followed by
a 2 mm slide: 13.0 N normal force (K &delta;<sup>1.5</sup>) and a tangential force that saturates at
&mu; f<sub>n</sub> = 6.5 N.</p>
</html>"));
end SingleContact;
