within ;
package SoftGrasp "Contact and deformable-body models for grasping 3D deformable objects (Zaidi et al., Appl. Sci. 2020, 10, 8736)"
  annotation(
    version = "0.1.0",
    Documentation(info = "<html>
<p>Equation-based models of the softgrasp planner. SI units everywhere (m, N, Pa, kg, s).
The library does not use the Modelica Standard Library, so that it compiles with small compilers
(rumoca 0.9.20) as well as with OpenModelica or Dymola.</p>
<ul>
<li><code>Functions</code>: the contact law of the paper (eqs. 4-10) and the nonlinear edge spring law.</li>
<li><code>SingleContact</code>: a rigid hemispherical fingertip indenting and sliding on a foam body.</li>
<li><code>CompressionTestCube</code>, <code>CompressionTestCylinder</code>: a rigid platen compressing a
mass-spring specimen, for parameter identification (generated from a mesh by
<code>orchestrator/modelgen.py</code>; regenerate, never edit).</li>
</ul>
</html>"));
end SoftGrasp;
