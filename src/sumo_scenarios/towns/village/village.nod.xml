<nodes>
    <node id="V0"  x="-600" y="0"/>
    <node id="T1"  x="-200" y="0"   type="priority"/>
    <node id="T2"  x="200"  y="0"   type="priority"/>
    <node id="V3"  x="900"  y="0"/>
    <node id="TS1" x="-200" y="-300"/>
    <node id="TN2" x="200"  y="300"/>
</nodes>
