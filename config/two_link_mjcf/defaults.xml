<!-- Default classes of two_link.xml, in a file of their own as MJCF models often keep them. -->
<mujoco>
  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>
      <default class="visual">
        <geom type="mesh" contype="0" conaffinity="0" group="2" rgba="0.8 0.8 0.85 1"/>
      </default>
      <default class="collision">
        <geom type="capsule" group="3"/>
      </default>
    </default>
  </default>
</mujoco>
