<?xml version="1.0"?>
<!-- PROTOCOL_VERSION (id 300) as mavlink/mavlink's common.xml defines it (deprecated there in
     2025-11, and in none of pymavlink 2.4.50's bundled dialects). pymavlink's mavgen builds the
     message from this definition at first use (mavhil/link/extra.py); its CRC_EXTRA follows
     from the field types and names, in this order. -->
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <messages>
    <message id="300" name="PROTOCOL_VERSION">
      <description>The MAVLink versions a node speaks, asked for in the version handshake.</description>
      <field type="uint16_t" name="version">MAVLink version in use, times 100 (200: MAVLink 2).</field>
      <field type="uint16_t" name="min_version">Lowest MAVLink version supported, times 100.</field>
      <field type="uint16_t" name="max_version">Highest MAVLink version supported, times 100.</field>
      <field type="uint8_t[8]" name="spec_version_hash">First 8 bytes of the git hash of the message definitions.</field>
      <field type="uint8_t[8]" name="library_version_hash">First 8 bytes of the git hash of the MAVLink library.</field>
    </message>
  </messages>
</mavlink>
