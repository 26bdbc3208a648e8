<nodes>
    <node id="J00" x="0" y="0" type="traffic_light"/>
    <node id="J01" x="0" y="160" type="traffic_light"/>
    <node id="J02" x="0" y="320" type="traffic_light"/>
    <node id="J10" x="160" y="0" type="traffic_light"/>
    <node id="J11" x="160" y="160" type="traffic_light"/>
    <node id="J12" x="160" y="320" type="traffic_light"/>
    <node id="J20" x="320" y="0" type="traffic_light"/>
    <node id="J21" x="320" y="160" type="traffic_light"/>
    <node id="J22" x="320" y="320" type="traffic_light"/>
    <node id="W0" x="-180" y="0"/>
    <node id="E0" x="500" y="0"/>
    <node id="W1" x="-180" y="160"/>
    <node id="E1" x="500" y="160"/>
    <node id="W2" x="-180" y="320"/>
    <node id="E2" x="500" y="320"/>
    <node id="S0" x="0" y="-180"/>
    <node id="N0" x="0" y="500"/>
    <node id="S1" x="160" y="-180"/>
    <node id="N1" x="160" y="500"/>
    <node id="S2" x="320" y="-180"/>
    <node id="N2" x="320" y="500"/>
</nodes>
