<nodes>
    <node id="RE" x="30"   y="0"/>
    <node id="RN" x="0"    y="30"/>
    <node id="RW" x="-30"  y="0"/>
    <node id="RS" x="0"    y="-30"/>
    <node id="EE" x="380"  y="0"/>
    <node id="NN" x="0"    y="380"/>
    <node id="WW" x="-380" y="0"/>
    <node id="SS" x="0"    y="-380"/>
    <node id="NE" x="380"  y="380"/>
</nodes>
