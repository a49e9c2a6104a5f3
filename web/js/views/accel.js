// The accel procedure (being built): see the contract in sensor.js.
import { h } from '../dom.js';
export function mount(el) {
  el.append(h('p', { class: 'note' }, 'The accel steps are being built.'));
  return {};
}
