<?xml version="1.0"?>
<!-- The mavlink XML definitions (development.xml, common.xml) of the messages PX4 sends that
     pymavlink 2.4.50 does not define; tests/sitl/test_px4.py checks the SITL's frames against them. -->
<mavlink>
  <version>3</version>
  <messages>
    <message id="8" name="LINK_NODE_STATUS">
      <description>Status generated in each node in the communication chain and injected into MAVLink stream.</description>
      <field type="uint64_t" name="timestamp" units="ms">Timestamp</field>
      <field type="uint8_t" name="tx_buf" units="%">Remaining free transmit buffer space</field>
      <field type="uint8_t" name="rx_buf" units="%">Remaining free receive buffer space</field>
      <field type="uint32_t" name="tx_rate" units="bytes/s">Transmit rate</field>
      <field type="uint32_t" name="rx_rate" units="bytes/s">Receive rate</field>
      <field type="uint16_t" name="rx_parse_err" units="bytes">Number of bytes that could not be parsed correctly.</field>
      <field type="uint16_t" name="tx_overflows" units="bytes">Transmit buffer overflows.</field>
      <field type="uint16_t" name="rx_overflows" units="bytes">Receive buffer overflows.</field>
      <field type="uint32_t" name="messages_sent">Messages sent</field>
      <field type="uint32_t" name="messages_received">Messages received</field>
      <field type="uint32_t" name="messages_lost">Messages lost</field>
    </message>
    <message id="380" name="TIME_ESTIMATE_TO_TARGET">
      <description>Time/duration estimates for various events and actions given the current vehicle state and position.</description>
      <field type="int32_t" name="safe_return" units="s">Estimated time to complete the vehicle's configured "safe return" action from its current position</field>
      <field type="int32_t" name="land" units="s">Estimated time for vehicle to complete the LAND action from its current position</field>
      <field type="int32_t" name="mission_next_item" units="s">Estimated time for reaching/completing the currently active mission item</field>
      <field type="int32_t" name="mission_end" units="s">Estimated time for completing the current mission</field>
      <field type="int32_t" name="commanded_action" units="s">Estimated time for completing the current commanded action</field>
    </message>
    <message id="410" name="EVENT">
      <description>Event message.</description>
      <field type="uint8_t" name="destination_component">Component ID</field>
      <field type="uint8_t" name="destination_system">System ID</field>
      <field type="uint32_t" name="id">Event ID</field>
      <field type="uint32_t" name="event_time_boot_ms" units="ms">Timestamp</field>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="log_levels">Log levels</field>
      <field type="uint8_t[40]" name="arguments">Arguments</field>
    </message>
    <message id="411" name="CURRENT_EVENT_SEQUENCE">
      <description>Regular broadcast for the current latest event sequence number for a component.</description>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="flags" enum="MAV_EVENT_CURRENT_SEQUENCE_FLAGS">Flag bitset.</field>
    </message>
  </messages>
</mavlink>
