within ;
package SoftGrasp "Contact and deformable-body models for grasping 3D deformable objects (Zaidi et al., Appl. Sci. 2020, 10, 8736)"
  annotation(
    version = "0.1.0",
    Documentation(info = "<html>
<p>Equation-based models of the softgrasp planner. SI units everywhere (m, N, Pa, kg, s).
The library does not use the Modelica Standard Library, so that it compiles with small compilers
(rumoca 0.9.20) as well as with OpenModelica or Dymola.</p>
<ul>
<li><code>Units</code>: the SI types (named as in <code>Modelica.Units.SI</code>).</li>
<li><code>Functions</code>: the contact law of the paper (eqs. 4-10).</li>
<li><code>SingleContact</code>: a rigid hemispherical fingertip indenting and sliding on a foam body.</li>
<li><code>CompressionTestCube</code>, <code>CompressionTestCylinder</code>: a rigid platen compressing a
meshed specimen of a hyperelastic tetrahedral body law (Yeoh; hyperfoam), for parameter identification
(generated from a mesh and the law by <code>orchestrator/model/modelgen.py</code>; regenerate, never edit).
Every tetrahedron carries the energy W(I1, I2, J) of a compressible isotropic law; the node forces
are -dW/dx, written out per tetrahedron (see <code>orchestrator/model/material.py</code> for the laws
and their uniaxial responses).</li>
<li><code>Examples</code>: experiments to simulate (<code>PressAndSlide</code>, <code>CompressCube</code>).</li>
</ul>
<p>The grasp bodies of <code>softgrasp run</code> are generated per mesh and grasp as
self-contained packages (this library's <code>Units</code> and <code>Functions</code> plus the body
model) and built into FMUs; the paper objects' bodies are committed in <code>fmus/</code>.</p>
</html>"));
end SoftGrasp;
