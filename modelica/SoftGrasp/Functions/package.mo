within SoftGrasp;
package Functions "Contact law (eqs. 4-10 of the paper)"
  annotation(Documentation(info = "<html>
<p>The constitutive functions of the softgrasp models, after Zaidi et al., <em>Grasp Planning
Pipeline for Robust Manipulation of 3D Deformable Objects with Industrial Robotic Hand + Arm
Systems</em>, Appl. Sci. 2020, 10, 8736, eqs. 4-10:</p>
<ul>
<li><code>effectiveModulus</code>: &Psi; = 1/((1 - &nu;<sub>1</sub><sup>2</sup>)/E<sub>1</sub> + (1 - &nu;<sub>2</sub><sup>2</sup>)/E<sub>2</sub>) (eq. 7);</li>
<li><code>contactStiffness</code>: K = 2 &Psi; &radic;R (eq. 6); <code>contactDamping</code>: C = 4 &pi; R &gamma; (eq. 8);</li>
<li><code>normalForce</code>: f<sub>n</sub> = max(0, K &delta;<sup>n</sup> + C d&delta;/dt) in contact, 0 out of contact (eqs. 4-5);</li>
<li><code>saturatedTangentialForce</code>: the stick spring-damper -(k<sub>t</sub> w + c<sub>t</sub> dw/dt) (eq. 10) saturated at &mu; f<sub>n</sub> (eq. 9).</li>
</ul>
<p>rumoca 0.9.20 constant-folds if-expressions inside functions and writes <code>sign()</code> into C
as an undefined function, so the functions use <code>min</code>/<code>max</code> instead; callers
pass plain variables, parameters or literals (expression arguments to functions using min/max
crash that compiler).</p>
</html>"));
end Functions;
